"""Controller blocks and their training code (PI, dq-decoupling, DRL agent): later issues."""
