"""The offline engine: batched tracing in the simulator's worlds, datasets, the paper's
experiments and their registry, robustness and recovery studies, figures. Free of ROS."""
