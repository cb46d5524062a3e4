"""``advcurio-collect``: roll out a policy in the bin-arm sim or any LeRobot env and write a LeRobotDataset.

Examples::

    advcurio-collect --domain=A --policy=random --episodes=100 --repo_id=local/advcurio_a_random
    advcurio-collect --config_path=datasets_cfg/domain_b_control.json --root=/tmp/b_control
    advcurio-collect --config_path=datasets_cfg/domain_a_random.json --resume=true   # after a crash
    advcurio-collect --config_path=datasets_cfg/domain_b_interaction.json   # scripted, with annotations
    advcurio-collect --env.type=advcurio --policy=curious --policy_path=CKPT --repo_id=local/b_env_curious
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from lerobot_advcurio.cli._cli import (
    ENVIRONMENT,
    SIZE_HINT,
    as_interrupt,
    fail,
    interrupted_status,
    os_error,
    parse,
    size_flags,
    stop_cleanly_on_sigterm,
)
from lerobot_advcurio.data.collect_config import CollectConfig
from lerobot_advcurio.data.lerobot_io import PushError

POLICIES = ("random", "curious", "scripted")


def policy_id(cfg: CollectConfig) -> str:
    """What the resume check compares: the policy and, for ``curious``, its checkpoint (by content,
    not by path: the dataset records this and a push publishes it) and CEM budget."""
    from lerobot_advcurio.data.card import planner_settings
    from lerobot_advcurio.data.collect import checkpoint_id

    if cfg.policy != "curious":
        return cfg.policy
    ckpt = checkpoint_id(cfg.policy_path) if cfg.policy_path else None
    p = planner_settings(cfg.policy_path, cfg.cem_samples, cfg.cem_iterations) if cfg.policy_path else {}
    return f"curious:{ckpt}:samples={p.get('cem_samples')}:iterations={p.get('cem_iterations')}"


def made_with(cfg: CollectConfig, summary: dict) -> dict:
    """How the dataset was made, for its record and card (``data.card.collection_record``)."""
    from lerobot_advcurio.data.card import collection_record

    env = None
    if cfg.env is not None:
        from lerobot_advcurio.data.env_collect import env_settings

        env = (cfg.env.type, json.loads(env_settings(cfg.env)))
    return collection_record(
        cfg.policy,
        episodes=summary.get("episodes", cfg.episodes),
        episode_length=cfg.episode_length,
        seed=cfg.seed,
        sim_domain=None if env else cfg.domain,
        env=env,
        policy_path=cfg.policy_path if cfg.policy == "curious" else None,
        cem=(cfg.cem_samples, cfg.cem_iterations),
        summary=summary,
    )


def check_online(cfg: CollectConfig) -> None:
    from lerobot_advcurio.data.collect import CollectionError

    if cfg.online_update_every is None:
        return
    if cfg.policy != "curious":
        raise CollectionError(
            f"--online_update_every refits the curious policy; it needs --policy=curious, not --policy={cfg.policy}"
        )
    for name in ("online_update_every", "online_update_steps", "online_batch_size"):
        if getattr(cfg, name) < 1:
            raise CollectionError(f"--{name} must be >= 1, got {getattr(cfg, name)}")
    if not 0.0 <= cfg.online_pretrain_share < 1.0:
        raise CollectionError(f"--online_pretrain_share must be in [0, 1), got {cfg.online_pretrain_share}")


def build_policy(cfg: CollectConfig, task: str | None = None):
    from lerobot_advcurio.data.collect import CollectionError

    if cfg.policy not in POLICIES:
        raise CollectionError(f"unknown policy {cfg.policy!r}: valid policies are {', '.join(POLICIES)}")
    if cfg.policy == "random":
        from lerobot_advcurio.data.random_policy import RandomPolicy

        return RandomPolicy(seed=cfg.seed)
    if cfg.policy == "scripted":
        if not cfg.autograsp:
            raise CollectionError("--policy=scripted leaves the gripper to autograsp; it needs --autograsp=true")
        return None  # made with the envs it reads (run)
    path = check_policy_path(cfg)
    from lerobot_advcurio.data.card import apply_cem_overrides
    from lerobot_advcurio.policy.runner import EnvPolicy, load_policy
    from lerobot_advcurio.sim.domains import get_domain

    try:
        policy, pre, post = load_policy(path, device=cfg.device)
    except ValueError as e:
        raise CollectionError(f"cannot load --policy_path {path}: {e}") from None
    if policy.config.type != "advcurio":
        raise CollectionError(f"--policy=curious needs an advcurio checkpoint, {path} is {policy.config.type!r}")
    apply_cem_overrides(policy.config, cfg.cem_samples, cfg.cem_iterations)
    return EnvPolicy(policy, pre, post, task=get_domain(cfg.domain).task if task is None else task)


def check_policy_path(cfg: CollectConfig) -> Path:
    """The curious policy's checkpoint folder, checked before anything else (CollectionError)."""
    from lerobot_advcurio.data.collect import CollectionError

    if not cfg.policy_path:
        raise CollectionError("--policy=curious needs --policy_path=<checkpoint>/pretrained_model")
    path = Path(cfg.policy_path)
    if not (path / "config.json").is_file() or not (path / "model.safetensors").is_file():
        raise CollectionError(
            f"--policy_path {path} is not a saved policy (no config.json + model.safetensors); "
            "point it at .../checkpoints/last/pretrained_model"
        )
    return path


ENV_ONLY_SIM = {  # flags that mean something only in the sim, with their defaults
    "domain": "A",
    "image_size": (48, 64),
    "autograsp": True,
    "num_envs": 1,
    "online_update_every": None,
    "heldout_annotations": False,
}


def run_env(cfg: CollectConfig) -> dict:
    """Collection from the LeRobot env ``cfg.env`` (``data.env_collect``)."""
    from lerobot_advcurio.data.collect import CollectionError
    from lerobot_advcurio.data.env_collect import (
        EnvCollectionSpec,
        LeRobotEnvPolicy,
        UniformRandomPolicy,
        check_checkpoint_features,
        collect_env,
        env_features,
        env_settings,
        frame_task,
        make_vector_env,
    )

    given = [
        name
        for name, default in ENV_ONLY_SIM.items()
        if (tuple(v) if isinstance(v := getattr(cfg, name), list) else v) != default
    ]
    if given:
        raise CollectionError(
            f"--{given[0]} is a sim setting; with --env.type={cfg.env.type} the env's own --env.* flags set it "
            "(drop it)"
        )
    if cfg.policy not in ("random", "curious"):
        raise CollectionError(f"--env.type collects with --policy=random or curious, not {cfg.policy!r}")
    if cfg.policy == "curious":
        check_policy_path(cfg)
    repo_id, root = cfg.resolved()
    spec = EnvCollectionSpec(
        env_type=cfg.env.type,
        env=env_settings(cfg.env),
        policy=policy_id(cfg),
        seed=cfg.seed,
        episode_length=cfg.episode_length,
        video=cfg.video,
        repo_id=repo_id,
        task=cfg.task,
    )
    spec.validate()
    try:
        vec = make_vector_env(cfg.env)
    except (ImportError, ModuleNotFoundError) as e:
        raise CollectionError(f"cannot make --env.type={cfg.env.type}: {e}; install the env's package") from None
    try:
        features = env_features(cfg.env, vec, cfg.video)
        task = frame_task(vec, cfg.task, cfg.env.type)
        if cfg.policy == "random":
            policy = UniformRandomPolicy(vec.single_action_space)
        else:
            env_policy = build_policy(cfg, task=task)
            check_checkpoint_features(env_policy.policy.config, features, cfg.env.type)
            policy = LeRobotEnvPolicy(env_policy, cfg.env, task)
        summary = collect_env(
            cfg.env, vec, policy, spec, root, cfg.episodes, features, resume=cfg.resume, progress=cfg.progress
        )
    finally:
        vec.close()
    return _published(summary, cfg, repo_id, root)


def run(cfg: CollectConfig) -> dict:
    from lerobot_advcurio.data.collect import CollectionError, CollectionSpec, collect, prepare

    if cfg.merge_shards:
        from lerobot_advcurio.data.shards import merge_shards

        repo_id, root = cfg.resolved()
        return _published(merge_shards(cfg.merge_shards, repo_id, root), cfg, repo_id, root)
    if cfg.shard:
        return _sharded(cfg)
    if cfg.env is not None:
        return run_env(cfg)
    check_online(cfg)  # the flags first, then a missing checkpoint, whatever the dataset folder holds
    if cfg.policy == "curious":
        check_policy_path(cfg)
    repo_id, root = cfg.resolved()
    spec = CollectionSpec(
        domain=cfg.domain,
        policy=policy_id(cfg),
        seed=cfg.seed,
        image_size=tuple(cfg.image_size),
        video=cfg.video,
        episode_length=cfg.episode_length,
        autograsp=cfg.autograsp,
        repo_id=repo_id,
        online_update_every=cfg.online_update_every or 0,
        online_update_steps=cfg.online_update_steps if cfg.online_update_every else 0,
        online_pretrain_share=cfg.online_pretrain_share if cfg.online_update_every else 0.0,
        heldout_annotations=cfg.heldout_annotations,
        task=cfg.task,
    )
    if cfg.num_envs < 1:
        raise CollectionError(f"--num_envs must be >= 1, got {cfg.num_envs}")
    prepare(root, spec, cfg.episodes, cfg.resume)  # fail fast, before the sim starts
    policy = build_policy(cfg)
    refit = None
    if cfg.online_update_every:
        from lerobot_advcurio.policy.online import OnlineRefit, pretrain_dataset

        refit = OnlineRefit(
            policy,
            every=cfg.online_update_every,
            steps=cfg.online_update_steps,
            batch_size=cfg.online_batch_size,
            seed=cfg.seed,
            source=cfg.policy_path,
            progress=cfg.progress,
            pretrain_share=cfg.online_pretrain_share,
            pretrain_dataset=pretrain_dataset(cfg.policy_path) if cfg.online_pretrain_share > 0 else None,
        )

    from lerobot_advcurio.sim.env import BinArmEnv

    envs = [  # each makes its renderer at its first reset, in this process
        BinArmEnv(
            domain=cfg.domain, image_size=spec.image_size, autograsp=cfg.autograsp, episode_length=cfg.episode_length
        )
        for _ in range(cfg.num_envs)
    ]
    if cfg.policy == "scripted":  # it reads the object poses of the env it acts in
        from lerobot_advcurio.data.scripted_policy import InteractionPolicies

        policy = InteractionPolicies(envs, seed=cfg.seed)
    try:
        summary = collect(envs, policy, spec, root, cfg.episodes, resume=cfg.resume, progress=cfg.progress, refit=refit)
    finally:
        for env in envs:
            env.close()
    return _published(summary, cfg, repo_id, root)


def _sharded(cfg: CollectConfig) -> dict:
    """Shard ``cfg.shard`` of the collection: its block of episodes, seeded as in the whole one."""
    import dataclasses

    from lerobot_advcurio.data.collect import CollectionError
    from lerobot_advcurio.data.shards import parse_shard

    if cfg.online_update_every:
        raise CollectionError(
            "--shard cannot split an online-refit collection (each refit needs every episode before it)"
        )
    try:
        index, of, first, count = parse_shard(cfg.shard, cfg.episodes)
    except ValueError as e:
        raise CollectionError(str(e)) from None
    _, root = cfg.resolved()
    root = Path(cfg.root) if cfg.root else root.with_name(f"{root.name}_shard{index}of{of}")  # one folder each
    block = dataclasses.replace(cfg, shard=None, seed=cfg.seed + first, episodes=count, root=str(root))
    block._shard = {
        "index": index,
        "of": of,
        "first_episode": first,
        "collection_seed": cfg.seed,
        "collection_episodes": cfg.episodes,
    }
    return run(block)


def _published(summary: dict, cfg: CollectConfig, repo_id: str, root: Path) -> dict:
    """The summary of a finished collection, pushed to the Hub first with ``--push_to_hub``."""
    from lerobot_advcurio.data.card import record_made_with, write_card

    summary["repo_id"] = repo_id
    if cfg.merge_shards:  # the merge wrote its record
        write_card(root, repo_id, cfg.tags)
    elif not summary.get("up_to_date") or cfg.push_to_hub:  # a resume with nothing to do writes nothing
        record_made_with(root, {**made_with(cfg, summary), **({"shard": cfg._shard} if cfg._shard else {})})
        write_card(root, repo_id, cfg.tags)
    if cfg.push_to_hub:
        push(repo_id, root, cfg)
        summary["pushed"] = True
    return summary


def push(repo_id: str, root: Path, cfg: CollectConfig) -> None:
    from lerobot_advcurio.data.card import dataset_card_arguments
    from lerobot_advcurio.data.lerobot_io import push_dataset

    push_dataset(
        repo_id,
        root,
        retry_hint="push it later with --resume=true --push_to_hub=true",
        private=cfg.private,
        **dataset_card_arguments(root, repo_id, cfg.tags)[1],
    )


def _staged_episodes(root) -> int:
    """How many collected episodes wait in ``root``'s staging folder (0 where there is none)."""
    from lerobot_advcurio.data.folders import layout

    try:
        return len(list(layout(root).staging.glob("ep_*.npz")))
    except OSError:
        return 0


def _interrupted(cfg: CollectConfig, e: KeyboardInterrupt) -> None:
    staged = _staged_episodes(cfg.resolved()[1])
    kept = f"{staged} episode(s) are staged" if staged else "nothing was staged yet"
    fail(
        "advcurio-collect",
        f"interrupted: {kept}; rerun the same command with --resume=true to go on",
        interrupted_status(e),
    )


def main(argv: list[str] | None = None) -> None:
    from lerobot.utils.import_utils import register_third_party_plugins

    from lerobot_advcurio.data.collect import CollectionError

    register_third_party_plugins()  # plugin envs (lerobot_env_*) register their --env.type
    cfg = parse(
        CollectConfig,
        "advcurio-collect",
        size_flags(sys.argv[1:] if argv is None else argv),
        hints={"image_size": SIZE_HINT},
    )
    stop_cleanly_on_sigterm()
    try:
        summary = run(cfg)
    except (CollectionError, PushError) as e:
        fail("advcurio-collect", str(e), 2 if isinstance(e, CollectionError) else 3)
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: what is kept and how to go on, in one line
        _interrupted(cfg, e)
    except OSError as e:  # disk full, read-only --root, ...: staged episodes stay, nothing half-written does
        root = cfg.resolved()[1].resolve()
        staged = _staged_episodes(root)
        fail(
            "advcurio-collect",
            os_error(
                e,
                root,
                rerun=f"rerun with --resume=true: the {staged} staged episode(s) are kept"
                if staged
                else "rerun the same command",
                not_writable="choose a writable --root",
            ),
            ENVIRONMENT,
        )
    except Exception as e:  # an interrupt that surfaced as another error (during an import, say)
        if (interrupt := as_interrupt(e)) is None:
            raise
        _interrupted(cfg, interrupt)
    earlier = summary.get("staged_before") or 0
    new = f"{summary.get('new_episodes', 0)} new episodes" + (
        f" (+{earlier} staged by an earlier run)" if earlier else ""
    )
    if summary.get("up_to_date"):
        print(f"{summary['root']} already holds {summary['episodes']} episodes; nothing to do")
    elif cfg.merge_shards:
        print(
            f"merged {summary['shards']} shards into {summary['episodes']} episodes -> {summary['root']} ({summary['repo_id']})"
        )
    elif cfg.env is not None:
        print(
            f"collected {new} ({summary['episodes']} in total) from env "
            f"{cfg.env.type} with policy {cfg.policy} -> {summary['root']} ({summary['repo_id']}); "
            f"{summary['actions_outside_bounds']} actions outside the env's action bounds"
        )
    else:
        print(
            f"collected {new} ({summary['episodes']} in total) of domain "
            f"{cfg.domain} with policy {cfg.policy} -> {summary['root']} ({summary['repo_id']}); "
            f"grasping in {100 * summary['grasp_fraction']:.1f}% of frames, "
            f"mean gripper force {summary['mean_gripper_force']:.2f} N"
            + (
                f"; a finger touches an object in {100 * summary['contact_fraction']:.1f}% of frames"
                if "contact_fraction" in summary
                else ""
            )
        )
        if "refits" in summary:
            print(
                f"online refit: {summary['refits']} refits, {summary['refit_steps']} training steps in "
                f"{summary['refit_seconds']:.0f} s; checkpoints in {summary['refits_folder']}"
            )
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
