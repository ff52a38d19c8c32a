"""The core: reference paths, the bus, the road-aligned model, the error hierarchy and the compiled
kernels' registry. Imports nothing else of busplan."""
