"""LAMMPS input templates (plain LAMMPS script with ${variables}); see README.md here."""
