; Visitall (IPC 2011), typed STRIPS. Written for demo2prog's tests.
; A robot walks over a grid of connected cells and has to visit the goal cells.
(define (domain visitall)
  (:requirements :strips :typing)
  (:types place - object)
  (:predicates (connected ?x - place ?y - place) (at-robot ?x - place) (visited ?x - place))
  (:action move
    :parameters (?curpos - place ?nextpos - place)
    :precondition (and (at-robot ?curpos) (connected ?curpos ?nextpos))
    :effect (and (at-robot ?nextpos) (not (at-robot ?curpos)) (visited ?nextpos))))
