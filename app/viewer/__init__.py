"""`tlight view`: the same pipeline as `tlight render` in a glfw window."""
