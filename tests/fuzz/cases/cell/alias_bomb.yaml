# Nine levels of nine aliases (9^9 nodes) as the cell's name: YAML's billion laughs (no result in 10 s).
a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]
a1: &a1 [*a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0, *a0]
a2: &a2 [*a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1, *a1]
a3: &a3 [*a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2, *a2]
a4: &a4 [*a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3, *a3]
a5: &a5 [*a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4, *a4]
a6: &a6 [*a5, *a5, *a5, *a5, *a5, *a5, *a5, *a5, *a5]
a7: &a7 [*a6, *a6, *a6, *a6, *a6, *a6, *a6, *a6, *a6]
a8: &a8 [*a7, *a7, *a7, *a7, *a7, *a7, *a7, *a7, *a7]
format: demo2prog/cell@1
name: *a8
world_frame: world
ontologies:
- duplo
robots:
  ur5e:
    model: ur5e
    controller: ur
    base:
      position:
      - 0
      - 0
      - 0
      rpy_deg:
      - 0
      - 0
      - 0
    home_deg:
    - 180
    - -90
    - 90
    - -90
    - -90
    - 0
    end_effectors:
    - gripper
    limits:
      max_tcp_speed: 1.0
      workspace:
        min:
        - 0.1
        - -0.5
        - 0.0
        max:
        - 0.8
        - 0.5
        - 0.7
    speeds:
      transfer: 0.25
      approach: 0.03
      joint: 1.0
      blend: 0.01
end_effectors:
  gripper:
    class: ParallelGripper
    model: two-finger gripper
    skills:
    - PickAndPlace
    - StackDuplo
    tcp:
      position:
      - 0
      - 0
      - 0.15
    mass: 0.6
    max_width: 0.085
    force: 30
    signals:
      close:
        output: 0
      open:
        output: 1
object_classes:
  Duplo2x2:
    size:
    - 0.0318
    - 0.0318
    - 0.0192
    mass: 0.006
    grasp:
      offset:
        position:
        - 0
        - 0
        - 0.0036
        rpy_deg:
        - 180
        - 0
        - 90
      approach: 0.07
      width: 0.0318
  Duplo2x4:
    size:
    - 0.0637
    - 0.0318
    - 0.0192
    mass: 0.011
    grasp:
      offset:
        position:
        - 0
        - 0
        - 0.0036
        rpy_deg:
        - 180
        - 0
        - 90
      approach: 0.07
      width: 0.0318
  DuploBasePlate:
    size:
    - 0.19
    - 0.19
    - 0.01
  Tray:
    size:
    - 0.25
    - 0.15
    - 0.01
