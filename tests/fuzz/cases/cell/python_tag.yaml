# A YAML tag that would run code under an unsafe loader: refused at its line.
format: demo2prog/cell@1
name: !!python/object/apply:os.system ["touch pwned"]
robots:
  ur5e: {model: ur5e, controller: ur}
