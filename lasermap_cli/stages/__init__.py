"""Pipeline stages: each module's ``run(ctx)`` reads what the stage needs from the log and OUT,
calls the stage's algorithm and writes its outputs atomically; ``lasermap run`` chains them."""
