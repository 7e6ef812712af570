# Wall-clock time of one pipeline stage for one frame (afford-logs).

# stage name: deproject, localize, sample (FPS, normalisation, mapping back), model;
# writing the frame's own messages comes after and is in the run summary only
string name
float32 ms
