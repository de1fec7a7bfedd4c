# myrmex_driver parameters (haptic_drivers/myrmex_driver_node.py DEFAULTS; a test keeps them
# equal). Types matter to ROS: write floats with a decimal point.
myrmex_driver:
  ros__parameters:
    # the module's USB CDC port, or a udev symlink to it (/dev/myrmex02: a stable name that
    # follows the module when it is plugged in again and gets another ttyACM)
    device: /dev/ttyACM0
    # USB CDC ignores the baud rate; termios wants one
    baudrate: 115200
    # datagram id of the module's sensor: 1 (assumption: the first logical sensor id; the
    # public sources do not name the module's ids)
    device_id: 1
    # [us] frame period sent at start, a multiple of 100 (the device's unit): 8000 = 125 Hz,
    # the stack's tactile_rate (the module's own default rate is not public); 0 = send no period
    period_us: 8000
    # frame id of myrmex/raw (myrmex_adapter sets tactile/image's own)
    frame_id: myrmex_sensor
    # [s] without a frame: diagnostics WARN, and stop/period/start is sent again
    timeout: 0.5
    # [s] between attempts to open a port that failed or vanished
    retry_period: 1.0
    # wire order -> row-major: 'identity', or a file of 256 indices (wire value k goes to
    # row-major index lut[k]); the public driver's table is not in the public sources
    lut: identity
