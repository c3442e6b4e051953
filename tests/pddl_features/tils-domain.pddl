; Timed initial literals (PDDL 2.2): the shop opens and closes at fixed times.
(define (domain shopping)
 (:requirements :typing :durative-actions :timed-initial-literals)
 (:types item)
 (:predicates (home) (shop) (open) (have ?i - item) (basket-free))
 (:durative-action go-to-shop
  :parameters ()
  :duration (= ?duration 5)
  :condition (at start (home))
  :effect (and (at start (not (home))) (at end (shop))))
 (:durative-action go-home
  :parameters ()
  :duration (= ?duration 5)
  :condition (at start (shop))
  :effect (and (at start (not (shop))) (at end (home))))
 (:durative-action buy
  :parameters (?i - item)
  :duration (= ?duration 3)
  :condition (and (over all (shop)) (over all (open)) (at start (basket-free)))
  :effect (and (at start (not (basket-free))) (at end (basket-free)) (at end (have ?i)))))
