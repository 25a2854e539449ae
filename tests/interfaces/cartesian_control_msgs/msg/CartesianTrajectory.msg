# header.frame_id is the frame in which all data from CartesianTrajectoryPoint[] is given
std_msgs/Header header
CartesianTrajectoryPoint[] points
string controlled_frame
