"""Print the full pinned lock of the running environment.

Skips distributions that ship inside another wheel (the ROS wheels carry their Python modules as
.egg-info entries that the package index does not serve), pip itself, and editable project packages.
"""

from importlib import metadata


def main() -> None:
    print("# Full lock generated from requirements.in by 'make lock'. Do not edit by hand.")
    lines = []
    for dist in metadata.distributions():
        path = str(getattr(dist, "_path", ""))
        name = dist.metadata["Name"]
        if path.endswith(".egg-info") or name == "pip" or dist.read_text("direct_url.json"):
            continue
        lines.append(f"{name}=={dist.version}")
    print("\n".join(sorted(set(lines), key=str.lower)))


if __name__ == "__main__":
    main()
