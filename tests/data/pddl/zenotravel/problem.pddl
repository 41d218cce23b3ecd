(define (problem zenotravel-3-1-2)
  (:domain zenotravel)
  (:objects plane1 - aircraft person1 person2 - person city0 city1 city2 - city
            fl0 fl1 fl2 fl3 - flevel)
  (:init (next fl0 fl1) (next fl1 fl2) (next fl2 fl3)
         (at plane1 city0) (fuel-level plane1 fl1) (at person1 city0) (at person2 city1))
  (:goal (and (at person1 city2) (at person2 city0))))
