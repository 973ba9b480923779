"""The zenoh swarm bus: messages (:mod:`.messages`), their key expressions (:mod:`.topics`),
the session of one agent (:mod:`.session`), configuration and security."""
