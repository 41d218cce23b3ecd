; The problem template (seed 002, Listing 3.1): commands in {{...}} are filled from the
; knowledge base's named graphs: the cell (devices, skills, reach), the state before the
; demonstration and the state after it, which is the goal.
(define (problem {{problemName}})
  (:domain {{domainName}})
  (:objects
    {{individualTypes}}
  )
  (:init
    {{predicates graph=":cell"}}
    {{predicates graph=":initial"}}
  )
  (:goal (and
    {{predicates graph=":goal"}}
  ))
)
