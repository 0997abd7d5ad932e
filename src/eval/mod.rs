//! Evaluation: light sweep, box projection, metrics (MSE, IoU, FLIP, confusion), report.
