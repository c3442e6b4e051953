; Linear continuous change (#t) with over-all numeric invariants: a rover's battery
; drains while it drives and fills while it charges, for as long as the planner chooses.
(define (domain rover-battery)
 (:requirements :typing :durative-actions :duration-inequalities :numeric-fluents :continuous-effects)
 (:types place)
 (:predicates (at ?p - place) (road ?a ?b - place) (charger ?p - place) (visited ?p - place))
 (:functions (battery) (distance ?a ?b - place) (drain) (charge-rate))
 (:durative-action drive
  :parameters (?from ?to - place)
  :duration (= ?duration (distance ?from ?to))
  :condition (and (at start (at ?from)) (at start (road ?from ?to))
                  (at start (>= (battery) (* (drain) (distance ?from ?to))))
                  (over all (>= (battery) 0)))
  :effect (and (at start (not (at ?from))) (at end (at ?to)) (at end (visited ?to))
               (decrease (battery) (* #t (drain)))))
 (:durative-action charge
  :parameters (?p - place)
  :duration (and (>= ?duration 1) (<= ?duration 50))
  :condition (and (over all (at ?p)) (at start (charger ?p)) (over all (<= (battery) 100)))
  :effect (increase (battery) (* (charge-rate) #t))))
