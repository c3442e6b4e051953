(define (problem shopping-1) (:domain shopping)
 (:objects bread milk - item)
 (:init (home) (basket-free) (at 12 (open)) (at 30 (not (open))))
 (:goal (and (have bread) (have milk) (home))))
