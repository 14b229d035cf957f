"""Projection of one MPI lbm step on a 2048^3 bed (slabs along the flow axis).

Model: a step costs max(inner update, halo transfer) + edge update + pack/unpack, with

* update rate per node = memory bandwidth / bytes per cell update (two lattices, float64:
  57 values x 8 B = 456 B; docs/performance.md "lbm: kernel speed" measured 0.77 of this
  roof on one core), shared by the ranks of a node;
* halo per rank and step: two messages (one per cut) of 5 populations x a padded plane
  x 8 B each way; between ranks of one node they are memory copies, between nodes they
  cross the network at its bandwidth plus latency; pack and unpack read and write them;
* the inner update (planes that read no ghost) overlaps the messages (non-blocking).

    .venv/bin/python benchmarks/lbm_mpi_model.py
"""

N = 2048
BYTES_UPDATE = 57 * 8          # two lattices, float64
BYTES_CELL = 342               # memory per cell, two lattices float64 (performance.md table)
ROOF_FRACTION = 0.77           # measured fraction of the bandwidth roof (one core, 128^3)
NODE_BW = 200e9                # B/s memory bandwidth of a two-socket node (assumed)
NODE_MEM = 256 * 2 ** 30       # B per node (assumed)
NET_BW = 12.5e9                # B/s per node and direction (100 Gb/s InfiniBand, assumed)
LATENCY = 2e-6                 # s per message (assumed)


def project(ranks, nodes):
    per_node = ranks // nodes
    planes = N // ranks
    cells = planes * N * N
    rate_rank = NODE_BW * ROOF_FRACTION / BYTES_UPDATE / per_node      # cell updates/s
    msg = 5 * (N + 2) ** 2 * 8                                          # B per message
    t_update = cells / rate_rank
    t_inner = t_update * max(planes - 2, 0) / planes
    t_edge = t_update - t_inner
    # messages that leave the node: the two cuts at the ends of a node's run of slabs
    off_node = 2 if nodes > 1 else 0
    t_net = off_node * msg / NET_BW + 2 * LATENCY
    # copies: pack + unpack of 4 messages per rank (read + write), all ranks of a node
    t_copy = per_node * 4 * msg * 2 / NODE_BW
    t_comm = t_net + t_copy
    t_step = max(t_inner, t_comm) + t_edge
    mem_rank = cells * BYTES_CELL
    return {"ranks": ranks, "nodes": nodes, "planes": planes, "mem_rank": mem_rank,
            "mem_node": mem_rank * per_node, "t_update": t_update, "t_comm": t_comm,
            "t_step": t_step, "glups": N ** 3 / t_step / 1e9,
            "efficiency": t_update / t_step}


def main():
    print(f"2048^3 = {N ** 3 / 1e9:.2f} G cells, {N ** 3 * BYTES_CELL / 2 ** 40:.2f} TiB "
          f"(two lattices, float64); node: {NODE_BW / 1e9:.0f} GB/s memory x {ROOF_FRACTION} "
          f"of the roof, {NODE_MEM / 2 ** 30:.0f} GiB; network {NET_BW / 1e9:.1f} GB/s, "
          f"{LATENCY * 1e6:.0f} us\n")
    print("| ranks | nodes | planes per slab | memory per rank | memory per node | update (s) | "
          "halo + copies (s) | step (s) | G cell updates/s | efficiency |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for ranks, nodes in ((64, 64), (512, 64), (512, 512)):
        r = project(ranks, nodes)
        fits = "" if r["mem_node"] <= NODE_MEM else " (does not fit)"
        print(f"| {ranks} | {nodes} | {r['planes']} | {r['mem_rank'] / 2 ** 30:.1f} GiB | "
              f"{r['mem_node'] / 2 ** 30:.0f} GiB{fits} | {r['t_update']:.3f} | {r['t_comm']:.3f} | "
              f"{r['t_step']:.3f} | {r['glups']:.1f} | {r['efficiency']:.2f} |")


if __name__ == "__main__":
    main()
