# A complex key (a sequence as a mapping key): unhashable in the cell's mapping.
format: demo2prog/cell@1
robots:
  ur5e: {model: ur5e, controller: ur}
name: x
? [a, b]
: 1
