"""OpenGL plumbing: context creation and the shader system."""
