"""What the service runs behind its routes: the worker pool, the event hub, aggregation, policy maps."""
