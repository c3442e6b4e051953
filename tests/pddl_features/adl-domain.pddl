; ADL conditions (or, imply, exists, forall, not over a conjunction) and conditional
; effects at the end (one of them on a condition judged at the start), in a durative
; domain: a robot cleans rooms, some locked.
(define (domain adl-rooms)
 (:requirements :typing :durative-actions :adl)
 (:types room item)
 (:predicates (at ?r - room) (connected ?a ?b - room) (in ?i - item ?r - room)
              (carrying ?i - item) (key-for ?i - item ?r - room) (locked ?r - room)
              (dark ?r - room) (clean ?r - room) (dusty) (sealed))
 (:durative-action move
  :parameters (?from ?to - room)
  :duration (= ?duration 5)
  :condition (and (at start (at ?from))
                  (at start (or (connected ?from ?to) (connected ?to ?from)))
                  (at start (imply (locked ?to)
                                   (exists (?k - item) (and (carrying ?k) (key-for ?k ?to))))))
  :effect (and (at start (not (at ?from))) (at end (at ?to))
               (when (at start (not (clean ?from))) (at end (dusty)))
               (when (at end (dark ?to)) (at end (not (dark ?to))))))
 (:durative-action pick
  :parameters (?i - item ?r - room)
  :duration (= ?duration 2)
  :condition (and (over all (at ?r)) (at start (in ?i ?r)))
  :effect (and (at start (not (in ?i ?r))) (at end (carrying ?i))))
 (:durative-action wipe
  :parameters (?r - room)
  :duration (= ?duration 3)
  :condition (and (over all (at ?r)) (at start (not (and (clean ?r) (not (dusty)))))
                  (over all (not (dark ?r))))
  :effect (and (at end (clean ?r)) (at end (not (dusty)))))
 (:durative-action seal
  :parameters (?r - room)
  :duration (= ?duration 2)
  :condition (and (at start (at ?r))
                  (at start (forall (?x - room) (or (clean ?x) (locked ?x))))
                  (at start (not (dusty))))
  :effect (at end (sealed))))
