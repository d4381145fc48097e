# roll-out Q-learning with the critic "quadratic without mixed terms" (the paper's
# commented-out alternative): J as rql, Q(z) = sum_a w_a z_a^2
name: rql_diag
