# Objects and affordance predictions of one depth frame, published by afford-logs infer on
# /afford/frame. The points of every object are on /afford/points with the same header.

# stamp and frame_id of the depth image the objects were found in (camera optical frame)
std_msgs/Header header

# index of the depth frame in the input recording (0-based, counted before --stride)
uint32 frame_index

# query labels in model order; affordance_id in /afford/points and the per-label arrays of
# each object index into this list; the last label is always "none" (background)
string[] labels

# point field name in /afford/points of each label's score (the label as an ASCII
# identifier: symbols as '_', accents folded, other text hashed; see schemas/README.md)
string[] label_fields

# the objects found in this frame, largest first
AffordanceObject[] objects

# milliseconds spent on this frame, one entry per pipeline stage
StageTiming[] timings

# this frame's up in header.frame_id (unit vector: the z of every object frame), and where it
# came from: support_plane, accelerometer or camera (see AffordanceObject.up_source)
geometry_msgs/Vector3 up
string up_source
