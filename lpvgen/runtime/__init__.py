"""What every stage may use.

Typed errors, atomic outputs and folder locks, interrupts, deadlines, progress lines, resource paths,
the version.
"""
