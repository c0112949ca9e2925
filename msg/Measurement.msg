# One measurement of a robot's variables (fgddf_ros), e.g. a relative target position
# y = t + s + v from motion capture. Published on /<robot>/measurements.
std_msgs/Header header          # stamp = time the measurement was taken
string source                   # producer (e.g. vicon_measurements); with seq identifies it
uint32 seq                      # producer-side counter
string sensor                   # sensor type as in the scenario: biased_position, bias, range_bearing_*
string[] variables              # measured variable names, in the scenario's order for this sensor
int32 landmark                  # landmark index for range_bearing_landmarks, else -1
float64[] value                 # measured value z
float64[] covariance            # noise covariance R, row-major (validated symmetric positive definite)
