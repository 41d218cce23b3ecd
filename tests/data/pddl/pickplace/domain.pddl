; A robotics pick-and-place domain in the spirit of seed 002, Listing 2.4. Written for demo2prog's tests.
(define (domain pickplace)
  (:requirements :strips :typing)
  (:types part - physicalobject pose physicalobject)
  (:predicates (hasPose ?o - physicalobject ?p - pose) (canBeMoved ?o - physicalobject))
  (:action move
    :parameters (?part - part ?from - pose ?to - pose)
    :precondition (and (canBeMoved ?part) (hasPose ?part ?from))
    :effect (and (not (hasPose ?part ?from)) (hasPose ?part ?to))))
