"""Trained model files shipped with IIW (ONNX) and their model cards."""
