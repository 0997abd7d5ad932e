//! The visibility classifier: layers, batch norm, loss, Adam, encodings, model files.
