"""What every layer uses: the CPU and compile settings, the name registries, device meshes."""
