"""The GL core: the context, the shader library, the pipeline, the frame, GPU records, sampling."""
