# A !!map tag on a sequence (a TypeError out of the YAML constructor).
format: demo2prog/cell@1
robots:
  ur5e: {model: ur5e, controller: ur}
name: !!map [1]
