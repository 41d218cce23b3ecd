"""The cell's one geometric model, shared by lowering, the passes and validation.

`tools.py` says what an end effector looks like (palm, fingers at an opening, a powered
tool's shaft); `world.py` holds the cell in pybullet — robot links from their URDFs,
tools, held parts, objects, containers, the table, the other robots where they are —
and answers one question for every stage: what touches what, within which clearance
(`Clearance`: validation tolerates shallow contacts, compiling keeps gaps).
`paths.py` samples motions the way the controller moves, so that a compile checks the
very samples the validator will; `planner.py` finds collision-free joint paths (OMPL).
"""
