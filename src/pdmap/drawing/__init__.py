"""Drawing: the figure style and saving, lattice panels, diagrams, Rerun logs."""
