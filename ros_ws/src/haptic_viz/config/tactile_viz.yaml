# tactile_viz parameters (haptic_viz/tactile_viz_node.py DEFAULTS; a test keeps them equal).
# Pad size and taxel pitch are not here: the pad's extent is the MJCF's, the pitch that over
# rows / cols.
tactile_viz:
  ros__parameters:
    rows: 16                    # taxels of tactile/image (the contract: 16 x 16); others dropped
    cols: 16
    upscale: 8                  # pixels per taxel side of tactile/image_mono8 (128 x 128)
    marker_max_height: 0.02     # [m] a cube at pressure 1 stands this far out of the pad face
    max_rate: 30.0              # [Hz wall] at most this many outputs per second; 0 = every image
