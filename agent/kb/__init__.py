"""The knowledge base: mergeable mission state (pure) and its durable SQLite store."""
