; Duration constraints 'at start' and 'at end', and durations the planner chooses:
; cooking takes at least the meal's time, and must end while the guests' patience
; (read at the end) lasts; entertaining them, even while cooking, buys patience.
(define (domain dinner)
 (:requirements :typing :durative-actions :duration-inequalities :numeric-fluents)
 (:types meal)
 (:predicates (raw ?m - meal) (cooked ?m - meal) (stove-free) (jokes-left))
 (:functions (cook-time ?m - meal) (patience) (served))
 (:durative-action cook
  :parameters (?m - meal)
  :duration (and (at start (>= ?duration (cook-time ?m))) (at end (<= ?duration (patience))))
  :condition (and (at start (raw ?m)) (at start (stove-free)))
  :effect (and (at start (not (raw ?m))) (at start (not (stove-free)))
               (at end (stove-free)) (at end (cooked ?m)) (at end (increase (served) 1))))
 (:durative-action entertain
  :parameters ()
  :duration (and (>= ?duration 1) (<= ?duration 4))
  :condition (at start (jokes-left))
  :effect (and (at start (not (jokes-left))) (at end (increase (patience) (* 3 ?duration))))))
