# Parameters of the sensor adapters; every value restates the code default exactly (the DEFAULTS
# dicts of haptic_drivers/myrmex_adapter.py and ft_adapter.py, and the nodes' own
# declare_parameter literals). Types matter to ROS: write floats with a decimal point.
myrmex_adapter:
  ros__parameters:
    # taxels: the Myrmex frame is 16 x 16, the contract's image too
    rows: 16
    cols: 16
    # ADC counts: the Myrmex's 12-bit range (raw values outside [0, full_scale] are refused)
    full_scale: 4095
    # bool: the Myrmex reads full_scale unloaded, so pressure = 1 - raw / full_scale
    inverted: true
    # degrees counter-clockwise (0|90|180|270), after reshaping row-major: how the pad is
    # mounted; calibrate so a press at the +x, +y corner of myrmex_sensor lands at image[0, 0]
    rotate: 0
    # bool: reverse the row order after rotating (a mirrored mounting or readout)
    flip_rows: false
    # bool: reverse the column order after rotating and flip_rows
    flip_cols: false
    # normalised pressure: below this -> 0; 0 = off (raise it to the unloaded pad's ADC noise)
    zero_threshold: 0.0
    # frame id of tactile/image: the contract's sensor frame (centre of the pad's sensing face)
    tactile_frame: myrmex_sensor

ft_adapter:
  ros__parameters:
    # Hz: first-order low-pass cutoff; 0 = off, since the glance and controller force stops
    # want the unfiltered force (a filter delays the stop by ~1 / (2 pi cutoff_hz))
    cutoff_hz: 0.0
    # +1 or -1: +1 when the sensor reports the robot side's force on the tool side (the
    # contract's ft_sensor wrench); -1 when it reports the opposite
    sign: 1
    # readings: the window an ft_sensor/tare call averages into the bias (50 = 0.4 s at 125 Hz);
    # the stack needs no bias, the glance controller tares itself per glance
    tare_samples: 50
    # frame id of ft_sensor/wrench: the contract's F/T measuring frame
    ft_frame: ft_sensor
