"""Robot shape control: robot link, stub servers, Jacobian control law, closed loop."""
