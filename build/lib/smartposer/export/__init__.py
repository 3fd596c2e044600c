"""SmartPoser export: the torch model, checkpoint I/O, streaming wrappers and the Core ML / ONNX converters."""

__version__ = "0.1.0"
