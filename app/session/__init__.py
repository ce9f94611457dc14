"""The closed-loop session: agent moves out as markers, decoded ErrPs back to the agent."""
