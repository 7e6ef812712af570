# One localized object of one frame, with its affordance summary (afford-logs).

# tracking id, stable across frames while the object stays in view; object_id in /afford/points
uint16 id

# centroid and axis-aligned bounding box of the object's points, metres, header.frame_id
geometry_msgs/Point centroid
geometry_msgs/Point box_min
geometry_msgs/Point box_max

# number of object points (all written to /afford/points) and of points the model saw
uint32 point_count
uint32 sample_count

# per query label (same order as AffordanceFrame.labels): share of the object's points whose
# most likely label it is, and the highest probability of that label on any point
float32[] label_fraction
float32[] label_max_score

# the label with the largest share among the labels other than "none" ("none" when no point
# prefers another label), and that share
string dominant_label
float32 dominant_fraction

# the object frame the model saw this object in (schemas/README.md): z up, away from the
# support; x the camera's horizontal view direction; origin the centroid. Its orientation in
# header.frame_id: the rotation from the object frame to the camera optical frame
geometry_msgs/Quaternion orientation

# where the object frame's up (z) came from: support_plane (the plane the objects stand on),
# accelerometer (the recording's), camera (the camera's -y: neither was available)
string up_source
