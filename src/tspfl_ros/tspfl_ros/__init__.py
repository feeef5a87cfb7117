"""ROS plumbing shared by the tspfl nodes: QoS, stamps, spinning, CDR, parameters, message conversion."""
