import json, os
from services.common.schemas.runs import RunRequest
from tests.orchestrator.test_loop import wait_run


def test_dbg(orchestrator):
    spec = json.loads(os.environ["DBG_RUN"])
    orchestrator.start_run(RunRequest(run_id="dbg", **spec))
    done = wait_run(orchestrator, "dbg", lambda s: s.status == "SUCCEEDED", timeout=900)
    print("BASE", done.baseline_f1)
    for s in done.loops:
        print(
            "LOOP",
            s.loop,
            s.interactions,
            s.scenes,
            round(s.mean_reward, 3),
            s.model_loss,
            s.validation_f1,
            s.validation_mcc,
            round(s.explore_s, 1),
            round(s.train_s, 1),
        )
    print(orchestrator.run_logs("dbg").logs[-3000:])


def test_dbg_detail(stack, orchestrator, tokens):
    import asyncio, numpy as np
    from services.common.clients.env import AsyncEnvClient
    from services.common.clients.model import AsyncModelClient
    from services.common.adaptation import decide, final_graph
    from services.common.scoring import score_graph
    from services.common.budget import interaction_budget

    spec = json.loads(os.environ["DBG_RUN"])
    orchestrator.start_run(RunRequest(run_id="dbg", **spec))
    done = wait_run(orchestrator, "dbg", lambda s: s.status == "SUCCEEDED", timeout=900)
    env, model, _ = stack

    async def run():
        e = AsyncEnvClient(env.url, tokens["evaluator"])
        m = AsyncModelClient(model.url, tokens["evaluator"])
        items = sorted([(s.scene_id, s.num_objects) async for s in e.iter_scenes(split="train", room_type="bathroom")])
        for sid, n in items[-3:]:
            truth = np.asarray((await e.ground_truth(sid)).adjacency, bool)
            b = interaction_budget(n, fraction=0.2)
            obs = {}
            while True:
                post = np.asarray((await m.posterior(scene_id=sid, observed=obs)).posterior)
                if not obs:
                    prior = post
                d = decide(post, obs.keys(), budget_left=b - len(obs), stop_threshold=0.0)
                if d.next_object is None:
                    break
                obs[d.next_object] = [int(j) for j in np.flatnonzero(truth[d.next_object])]
            s = score_graph(final_graph(post), truth)
            trig = np.flatnonzero(truth.any(1))
            from services.common.adaptation import uncertainty

            u = uncertainty(prior)
            print(sid, "touched", list(obs), "triggers", list(trig), s)
            print(
                "  prior unc triggers",
                np.round(u[trig], 3),
                "mean all",
                u.mean().round(3),
                "max prior",
                prior.max().round(3),
                "prior mean",
                prior.mean().round(3),
            )

    asyncio.run(run())
