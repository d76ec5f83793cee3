# Published on /anomaly_detection_signal when introspection flags an anomaly.
Header header        # stamp = the time the anomaly was identified
int32 node_id
string node_name
float64 score        # the detector statistic that crossed the threshold
float64 threshold
