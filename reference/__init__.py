"""Mitsuba 3 ground truth for the sphere-on-a-plane scene (see ``../shared/DESIGN.md``).

`reference.renderer.ReferenceRenderer` renders every shading component and the pixel-centre
geometry; ``python -m reference render|dataset`` writes them to disk. Importing this package
does not import Mitsuba; `reference.renderer` does.
"""
