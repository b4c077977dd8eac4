"""What a person sees: the Meshcat scene and HTML, snapshots, plots and terminal progress."""
