# Wall-clock time of one pipeline stage for one frame (afford-logs).

# stage name: deproject, localize, sample, model, write
string name
float32 ms
