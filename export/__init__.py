"""SmartPoser export: the torch model, checkpoint I/O, streaming wrappers and the Core ML / ONNX converters."""

from smartposer.runtime_ref.version import __version__

__all__ = ["__version__"]
