(define (problem shopping-closed) (:domain shopping)
 (:objects bread milk eggs - item)
 (:init (home) (basket-free) (open) (at 7 (not (open))) (at 20 (open)) (at 29 (not (open))))
 (:goal (and (have bread) (have milk) (have eggs) (home))))
