"""Design datasets: grammar-guided collection with contact features, random topologies, storage."""
