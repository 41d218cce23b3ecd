# A !!float tag on text that is no number (a ValueError out of the YAML constructor).
format: demo2prog/cell@1
robots:
  ur5e: {model: ur5e, controller: ur}
name: !!float abc
