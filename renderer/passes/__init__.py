"""The render passes, one module each; the methods (renderer/methods) put them in order."""
