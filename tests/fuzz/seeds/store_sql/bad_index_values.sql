UPDATE scenarios SET num_steps = -1, dt_s = 'x', duration_s = NULL;
